"""Training: one Lightning module and one trainer for every model."""
