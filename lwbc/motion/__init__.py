"""Human motion: canonical skeleton, loaders, built-in library, retargeting to the G1, motion library."""
