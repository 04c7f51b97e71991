"""Test configuration: property-based tests are derandomized, so that `make test` gives the same verdict on
every run and machine (hypothesis still explores its full, seeded set of cases)."""

from hypothesis import settings

settings.register_profile("beadpack", derandomize=True, database=None, print_blob=True)
settings.load_profile("beadpack")
