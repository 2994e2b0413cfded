"""Component ids, one constant each, prefixed by page."""

URL = "app-url"
PAGE = "app-page"
NAV = "app-nav"

OVERVIEW_VEHICLE = "overview-vehicle"
OVERVIEW_DATES = "overview-dates"
OVERVIEW_KPIS = "overview-kpis"
OVERVIEW_TREND = "overview-trend"
OVERVIEW_TEMPERATURE = "overview-temperature"
OVERVIEW_TABLE = "overview-table"
OVERVIEW_EMPTY = "overview-empty"

# --- temperature ---

# --- surface ---

# --- style ---

# --- explorer ---

# --- diagnosis ---

# --- sql ---
