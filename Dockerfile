# The irv command line in a container, for bakes on a cluster (deploy/k8s/README.md):
#   docker build -t irv:latest .
# Built without the window (`--no-default-features`: no winit, nothing to display).
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p irv --no-default-features

FROM debian:bookworm-slim
# Mesa's Vulkan drivers: `--backend auto` finds a GPU where the node exposes one, and
# bakes on the CPU otherwise.
RUN apt-get update \
    && apt-get install -y --no-install-recommends libvulkan1 mesa-vulkan-drivers \
    && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/irv /usr/local/bin/irv
CMD ["irv", "--help"]
