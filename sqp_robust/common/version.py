"""The package version, and the version of the JSON files it writes.

``SCHEMA_VERSION`` is written as ``schema_version`` into every JSON output (results, Monte
Carlo, sensitivity and sweep reports).  A renamed key is written under both names for one
minor version and read under either (``docs/CHANGELOG.md``); keys that METHOD.md names never
disappear.
"""

VERSION = "0.2.0"
SCHEMA_VERSION = "0.2"
