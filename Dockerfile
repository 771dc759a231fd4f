# skin_fenicsx in a container: the same Debian release and packages as CI, installed
# by the same setup script the README's commands use (the project in /app, its virtual
# environment in /opt/venv). Built and tested by `make test-container` (docs/container.md).
#   docker build -t skin-fenicsx .          (--build-arg DEBIAN_RELEASE=trixie for Debian 13)
#   docker run --rm -v "$PWD/results:/app/results" skin-fenicsx            # the demo
#   docker run --rm -v "$PWD/results:/app/results" skin-fenicsx \
#       mpirun -n 2 skin-fenicsx run configs/full.yaml --output results/full
ARG DEBIAN_RELEASE=bookworm
FROM debian:${DEBIAN_RELEASE}-slim
ENV DEBIAN_FRONTEND=noninteractive \
    OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
    OMPI_MCA_rmaps_base_oversubscribe=1 OPENBLAS_NUM_THREADS=1 \
    PATH=/opt/venv/bin:$PATH
RUN apt-get update -qq \
    && apt-get install -y -qq --no-install-recommends make git ca-certificates >/dev/null \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY . /app
RUN scripts/setup.sh /opt/venv && rm -rf /var/lib/apt/lists/*
CMD ["make", "demo", "VENV=/opt/venv"]
