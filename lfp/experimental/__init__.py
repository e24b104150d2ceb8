"""Ablations kept beside the product: options only an ablation's script uses."""
