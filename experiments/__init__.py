"""One-off studies: questions asked once of the shipped code, kept runnable (see README.md)."""
