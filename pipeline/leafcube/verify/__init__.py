"""The verifier: replay lookups a client recorded against the original BSP (``leafcube replay``)."""
