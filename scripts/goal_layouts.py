"""Write the layouts with 3, 4 and 6 goals (edge and ring families, sizes 9, 15, 25) into envs/.

    python scripts/goal_layouts.py [--out envs]

The placement rules are in ``legiq_torch/core/goal_layouts.py``.
"""

from legiq_torch.core.goal_layouts import main

if __name__ == "__main__":
    main()
