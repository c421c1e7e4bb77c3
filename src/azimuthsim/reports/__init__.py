"""Report writers: they run the models and write figures, tables and time series to a folder.

They sit above the models they report on (docs/architecture.md): nothing below imports them.
"""
