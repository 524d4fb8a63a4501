# The delivery service. Build: docker build -t warehouse-sim .   Run: docker compose up
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1

WORKDIR /app
COPY pyproject.toml README.md ./
COPY warehouse ./warehouse
COPY curricula ./curricula
COPY api ./api
RUN pip install '.[postgres]'

RUN useradd --create-home --uid 1000 warehouse
USER warehouse
EXPOSE 8000
CMD ["warehouse", "serve", "--host", "0.0.0.0"]
