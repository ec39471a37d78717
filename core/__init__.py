"""GRASS Studio core: shape structures, data sets, models. Importable without Qt."""
