"""Component ids, one constant each, prefixed by page."""

URL = "app-url"
PAGE = "app-page"
NAV = "app-nav"
FLEET_FILTER = "app-fleet-filter"  # the vehicle and dates the analysis pages share (dashboards.pages.overview.remember_filters)

OVERVIEW_VEHICLE = "overview-vehicle"
OVERVIEW_DATES = "overview-dates"
OVERVIEW_KPIS = "overview-kpis"
OVERVIEW_TREND = "overview-trend"
OVERVIEW_TEMPERATURE = "overview-temperature"
OVERVIEW_TABLE = "overview-table"
OVERVIEW_EMPTY = "overview-empty"
OVERVIEW_STYLE = "overview-style"
OVERVIEW_VEHICLES = "overview-vehicles"
OVERVIEW_TABLE_NOTE = "overview-table-note"

# --- temperature ---
TEMPERATURE_VEHICLE = "temperature-vehicle"
TEMPERATURE_DATES = "temperature-dates"
TEMPERATURE_COLOUR = "temperature-colour"
TEMPERATURE_BAND = "temperature-band"
TEMPERATURE_ADJUST = "temperature-adjust"
TEMPERATURE_SCATTER = "temperature-scatter"
TEMPERATURE_SUMMARY = "temperature-summary"

# --- surface ---
SURFACE_VEHICLE = "surface-vehicle"
SURFACE_DATES = "surface-dates"
SURFACE_GROUPING = "surface-grouping"
SURFACE_DISTRIBUTION = "surface-distribution"
SURFACE_EFFECTS = "surface-effects"
SURFACE_CONDITIONS = "surface-conditions"
SURFACE_SUMMARY = "surface-summary"

# --- style ---
STYLE_VEHICLE = "style-vehicle"
STYLE_DATES = "style-dates"
STYLE_METRIC = "style-metric"
STYLE_SCATTER = "style-scatter"
STYLE_CLASSES = "style-classes"
STYLE_SAVING = "style-saving"

# --- explorer ---
EXPLORER_VEHICLE = "explorer-vehicle"
EXPLORER_URL = "explorer-url"  # the page's own Location: the trip picked writes ?trip= (dashboards/pages/explorer.py)
EXPLORER_TRIP = "explorer-trip"
EXPLORER_COLOUR = "explorer-colour"
EXPLORER_STATUS = "explorer-status"
EXPLORER_SUMMARY = "explorer-summary"
EXPLORER_MODELS = "explorer-models"
EXPLORER_MAP = "explorer-map"
EXPLORER_SERIES = "explorer-series"
EXPLORER_EVENTS = "explorer-events"

# --- diagnosis ---
DIAGNOSIS_STATUS = "diagnosis-status"
DIAGNOSIS_FINDING = "diagnosis-finding"
DIAGNOSIS_FINDINGS_TABLE = "diagnosis-findings-table"
DIAGNOSIS_DETAIL = "diagnosis-detail"
DIAGNOSIS_DIMENSION = "diagnosis-dimension"
DIAGNOSIS_LOCATIONS = "diagnosis-locations"
DIAGNOSIS_RESIDUAL_X = "diagnosis-residual-x"
DIAGNOSIS_RESIDUALS = "diagnosis-residuals"
DIAGNOSIS_ERRORS = "diagnosis-errors"
DIAGNOSIS_UNEXPLAINED = "diagnosis-unexplained"
DIAGNOSIS_SUMMARY = "diagnosis-summary"

# --- sql ---
SQL_PRESET = "sql-preset"
SQL_TEXT = "sql-text"
SQL_RUN = "sql-run"
SQL_DOWNLOAD_BUTTON = "sql-download-button"
SQL_DOWNLOAD = "sql-download"
SQL_MESSAGE = "sql-message"
SQL_TABLE = "sql-table"
SQL_LIMITS = "sql-limits"
