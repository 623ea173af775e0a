"""People in the loop: a browser study of legibility with human (or simulated) observers."""
