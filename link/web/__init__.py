"""The browser dashboard: live (`uavplan-gcs --web`) and replay (`uavplan-replay`).

`model` (plain data: frames in, messages out), `live` (the GCS's observer),
`replay` (mission records and traces as frames, with a player), `server` (aiohttp
in the caller's loop) and `static/` (the page, Leaflet vendored). See
docs/dashboard.md.
"""
