"""The channel plan: laser wavelengths that let every ring reach the target range."""
