# The delivery service against PostgreSQL 15.
#   POSTGRES_PASSWORD=... WAREHOUSE_API_KEY=... docker compose up --build
# then: curl -H "X-API-Key: $WAREHOUSE_API_KEY" http://127.0.0.1:8000/fleets
services:
  db:
    image: postgres:15
    environment:
      POSTGRES_USER: warehouse
      POSTGRES_DB: warehouse
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD for the database}
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U warehouse -d warehouse"]
      interval: 2s
      timeout: 5s
      retries: 30
    restart: unless-stopped

  api:
    build: .
    depends_on:
      db:
        condition: service_healthy
    environment:
      WAREHOUSE_DATABASE_URL: postgresql+psycopg://warehouse:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD for the database}@db:5432/warehouse
      WAREHOUSE_ENVIRONMENT: production
      WAREHOUSE_API_KEY: ${WAREHOUSE_API_KEY:?set WAREHOUSE_API_KEY (clients send it as X-API-Key)}
      WAREHOUSE_TICK_RATE_HZ: ${WAREHOUSE_TICK_RATE_HZ:-10}
      WAREHOUSE_INSTANCE_NAME: api
    ports:
      - "127.0.0.1:8000:8000"
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 5
    restart: unless-stopped

volumes:
  pgdata:
