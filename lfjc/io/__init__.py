"""Reading logs and drawing figures."""
