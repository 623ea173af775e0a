"""Write the layouts with 3, 4 and 6 goals (edge and ring families, sizes 9, 15, 25) into legiq_torch/core/layouts/.

    python scripts/goal_layouts.py [--out legiq_torch/core/layouts]

The placement rules are in ``legiq_torch/core/goal_layouts.py``.
"""

from legiq_torch.core.goal_layouts import main

if __name__ == "__main__":
    main()
