"""Every query the dashboard runs, read-only, one module per page (SQL text in ``sql/dashboard/``)."""
