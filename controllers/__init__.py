"""Controller synthesis (LMI designs), reference controllers and independent certificates."""
