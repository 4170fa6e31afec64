"""Ring identification: which dip of the cold spectra belongs to which heater."""
