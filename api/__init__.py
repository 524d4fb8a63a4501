"""The delivery service: a FastAPI app over the warehouse simulation.

`api.app.create_app(settings)` builds the app; `api.server.serve` runs it with
uvicorn. Nothing here connects to a database at import time.
"""
