"""The fuzz corpus (issue 14): hostile landing zones made from real-looking uploads."""
