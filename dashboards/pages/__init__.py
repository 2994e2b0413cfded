"""One module per page: ``PATH``, ``TITLE``, ``layout(db_path)``, ``register_callbacks(app, db_path)``."""

from dashboards.pages import diagnosis, explorer, overview, sql, style, surface, temperature

PAGES = [overview, temperature, surface, style, explorer, diagnosis, sql]
