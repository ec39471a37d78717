"""The recursive autoencoder of GRASS (§4) with the VAE sampler of §5 (PyTorch)."""
