"""The PointNet joint labeller: data, network, training, inference."""

# Fine-tuning defaults, here where the CLI's help reads them without importing torch:
HOLDOUT = 0.2  # share of a fine-tune's own cloud set aside to pick its epoch and judge it
MIX_SCENES = 4  # generated scenes a fine-tune mixes in, so the model keeps what it knew
