"""CAN bus knowledge of the vehicles we log: signal database, checksums, frame codecs."""
