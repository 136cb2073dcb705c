# aloftd container: build stage from the project's own scripts, runtime stage
# with the shared libraries only.
#   docker build -f deploy/Dockerfile -t aloft .
#   docker run -p 50051:50051 aloft
# The binaries come from the `build` stage (from source, the default) or,
# with --build-arg BINARIES=prebuilt, from build/ of a context that holds
# binaries built on a bookworm host: scripts/image-test.sh builds the image
# that way, starts aloftd in it and checks its health.
ARG BINARIES=build

FROM debian:bookworm AS build
WORKDIR /src
COPY . .
RUN scripts/setup.sh && scripts/build.sh -DALOFT_BUILD_TESTS=OFF

FROM scratch AS prebuilt
COPY build/server/aloftd /src/build/server/aloftd
COPY build/clients/aloft /src/build/clients/aloft

FROM ${BINARIES} AS binaries

FROM debian:bookworm-slim
COPY deploy/runtime-packages.txt /tmp/runtime-packages.txt
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      $(grep -vE '^\s*(#|$)' /tmp/runtime-packages.txt) \
 && rm -rf /var/lib/apt/lists/* /tmp/runtime-packages.txt \
 && useradd --system --no-create-home aloft \
 && install -d -o aloft -m 700 /var/lib/aloft
COPY --from=binaries /src/build/server/aloftd /src/build/clients/aloft /usr/local/bin/
COPY deploy/aloftd.yaml /etc/aloft/aloftd.yaml
USER aloft
# The session store (store.sqlite_path): mount a volume here to keep
# sessions across container restarts.
VOLUME /var/lib/aloft
EXPOSE 50051 9464
HEALTHCHECK --interval=10s --timeout=5s CMD ["aloft", "--timeout", "3", "health"]
ENTRYPOINT ["aloftd", "--config", "/etc/aloft/aloftd.yaml"]
