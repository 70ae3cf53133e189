# One image for every role of an eTAMP deployment; the command picks it:
#   docker run IMAGE router --listen tcp/0.0.0.0:7447
#   docker run IMAGE serve --connect tcp/router:7447 --host 0.0.0.0
#   docker run IMAGE worker --connect tcp/router:7447
# Build from the repository root:  docker build -f docker/Dockerfile -t etamp:latest .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    RERUN_TELEMETRY=false

# libgomp: OpenMP runtime of the ompl wheel; no compilers, everything installs as wheels
RUN apt-get update \
    && apt-get install -y --no-install-recommends libgomp1 \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/etamp
# dependencies first (a layer that survives code edits), then the code itself
COPY pyproject.toml README.md ./
RUN python -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml','rb'))['project']['dependencies']))" \
        > /tmp/requirements.txt \
    && pip install -r /tmp/requirements.txt
COPY . .
RUN pip install --no-deps . && etamp --help > /dev/null

# non-root; the job database and recordings live in /var/lib/etamp (a volume in compose.yaml)
RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin etamp \
    && mkdir -p /var/lib/etamp/recordings /certs && chown -R etamp:etamp /var/lib/etamp /certs
USER etamp
WORKDIR /var/lib/etamp
VOLUME ["/var/lib/etamp"]
# /certs: TLS certificates and credentials (`etamp certs --out /certs`; the `certs` volume in compose.yaml)
EXPOSE 7447 8000

# The image-level check fits every role: the etamp process (PID 1) is alive. compose.yaml adds a check
# per role (router port open, API answering, worker live on the bus).
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD python -c "import os, sys; sys.exit(0 if os.path.exists('/proc/1/cmdline') and b'etamp' in open('/proc/1/cmdline','rb').read() else 1)"

ENTRYPOINT ["etamp"]
CMD ["serve", "--host", "0.0.0.0"]
