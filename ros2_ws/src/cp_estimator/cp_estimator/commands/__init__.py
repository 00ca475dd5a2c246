"""Offline command lines over bags: ``replay`` (one bag, the live node's pipeline) and
``fleet`` (an archive of bags on Dask, then the fused bridge states); ``trend_plots`` (fleet's
per-bridge figures: f1 over the date and against temperature); ``network`` (its per-bridge table
ranked by concern: network.csv / network.txt)."""
