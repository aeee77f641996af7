"""Reports from saved files: report pages, tables, plots, comparisons, t-SNE embedding, replay rendering, web viewer
(imports nothing heavy by itself)."""
