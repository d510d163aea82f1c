"""Training recipes: one readable script per recipe (``python -m train.ppo --help``)."""
