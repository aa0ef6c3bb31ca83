"""Raw file formats: one module per format, each listed once in :mod:`.registry`.

A format module knows how to recognise, date and read its files; it knows nothing of the file
index (``discover``) or the day build (``build``), which reach every format through the registry.
"""
