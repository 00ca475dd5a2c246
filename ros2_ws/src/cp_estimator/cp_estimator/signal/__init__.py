"""Signal processing of one record, pure numpy/scipy: zero-phase band filters (``filters``),
band-limited time derivatives (``derivatives``), white sensor noise through them
(``noise_floor``), amplitude spectra and peak identification (``spectrum``), removal of the
CP's tyre-pavement discontinuities (``discontinuities``)."""
