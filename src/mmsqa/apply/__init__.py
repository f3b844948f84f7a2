"""Every point corrected: the adjustment's corrections applied in one streaming pass per file."""
