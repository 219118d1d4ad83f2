"""Reports: figures of plans and layouts, the paper's figures, and the printable marker kit."""
