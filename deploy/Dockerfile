# The ActiveVital image that deploy/compose.yaml runs: one image, one process per container.
#   docker build -f deploy/Dockerfile -t activevital:0.1.0 .
FROM python:3.11-slim
RUN useradd --system --uid 10001 --home-dir /var/lib/activevital --shell /usr/sbin/nologin activevital \
 && mkdir -p /var/lib/activevital/recordings && chown -R activevital:activevital /var/lib/activevital
COPY . /src
RUN pip install --no-cache-dir /src && rm -rf /src
USER activevital
WORKDIR /var/lib/activevital
ENTRYPOINT ["activevital"]
