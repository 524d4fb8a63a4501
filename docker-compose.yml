# The delivery service against PostgreSQL 15.
#   cp .env.example .env      # then set POSTGRES_PASSWORD and WAREHOUSE_API_KEY in it
#   docker compose up --build
# then: curl -H "X-API-Key: $WAREHOUSE_API_KEY" http://127.0.0.1:8000/fleets
# The API builds its database URL from the WAREHOUSE_DB_* parts, URL-encoding the password,
# so the password may hold @ : / # or any other character.
services:
  db:
    image: postgres:15
    environment:
      POSTGRES_USER: warehouse
      POSTGRES_DB: warehouse
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD for the database (see .env.example)}
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      # Over TCP (-h 127.0.0.1): during its first start-up the image's server listens on the
      # Unix socket only, and a socket check would report it ready too early.
      test: ["CMD-SHELL", "pg_isready -h 127.0.0.1 -U warehouse -d warehouse"]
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
      WAREHOUSE_DB_HOST: db
      WAREHOUSE_DB_PORT: "5432"
      WAREHOUSE_DB_USER: warehouse
      WAREHOUSE_DB_NAME: warehouse
      WAREHOUSE_DB_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD for the database (see .env.example)}
      WAREHOUSE_ENVIRONMENT: production
      WAREHOUSE_API_KEY: ${WAREHOUSE_API_KEY:?set WAREHOUSE_API_KEY (clients send it as X-API-Key; see .env.example)}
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
