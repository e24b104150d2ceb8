"""The application: the command line, the reproduction, the Gymnasium environments, and the composition root (backends.py), the one place that opens drivers."""
