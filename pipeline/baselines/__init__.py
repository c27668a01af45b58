"""Global image descriptors the LIS paper compares against: Gist (:mod:`.gist`) and OmniGist
(:mod:`.omnigist`), written here from the publications (the Python Gist packages are GPL and
unmaintained)."""
