# The delivery service. Build: docker build -t warehouse-sim .
# Alone, on SQLite in a data volume:  docker run -p 127.0.0.1:8000:8000 -v warehouse-data:/data warehouse-sim
# Against PostgreSQL:                 cp .env.example .env  (fill it in), then docker compose up --build
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# A non-root user owns the app folder and the data volume.
RUN useradd --create-home --uid 1000 warehouse \
    && mkdir -p /app /data \
    && chown warehouse:warehouse /app /data
WORKDIR /app

# Dependencies first, in their own layer: a source change does not reinstall them.
COPY --chown=warehouse:warehouse pyproject.toml ./
RUN python -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb'))['project']; \
print('\n'.join(p['dependencies'] + p['optional-dependencies']['postgres']))" > /tmp/requirements.txt \
    && pip install -r /tmp/requirements.txt \
    && rm /tmp/requirements.txt

# Then the package itself (no dependency resolution left to do).
COPY --chown=warehouse:warehouse README.md ./
COPY --chown=warehouse:warehouse warehouse ./warehouse
COPY --chown=warehouse:warehouse curricula ./curricula
COPY --chown=warehouse:warehouse api ./api
RUN pip install --no-deps '.[postgres]' && rm -rf build ./*.egg-info

USER warehouse
# SQLite in the writable data volume unless WAREHOUSE_DB_HOST (or another WAREHOUSE_DATABASE_URL) is given.
ENV WAREHOUSE_DATABASE_URL=sqlite:////data/warehouse.db
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=5s --retries=5 \
    CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=3)"
CMD ["warehouse", "serve", "--host", "0.0.0.0"]
