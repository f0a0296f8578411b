"""The offline simulator ``llrr-simulate``: params files, voltage inputs, CSV and plots."""
