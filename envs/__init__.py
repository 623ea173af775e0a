"""The task layouts, one text file per task and size.

This folder is the layouts' one source. Installed, it is the package data
``legiq_torch.layouts`` (``pyproject.toml`` maps the package to this folder);
``legiq_torch.tasks.envs_dir`` finds it through ``importlib.resources``.
"""
