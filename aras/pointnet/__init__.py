"""The PointNet joint labeller: data, network, training, inference."""

HOLDOUT = 0.2  # share of a fine-tune's own cloud set aside to judge it on (light: CLI help reads it)
