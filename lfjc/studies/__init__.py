"""The studies: each one's runs, report and figures."""
