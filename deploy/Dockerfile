# aloftd container: build stage from the project's own scripts, runtime stage
# with the shared libraries only.
#   docker build -f deploy/Dockerfile -t aloft .
#   docker run -p 50051:50051 aloft
FROM debian:bookworm AS build
WORKDIR /src
COPY . .
RUN scripts/setup.sh && scripts/build.sh -DALOFT_BUILD_TESTS=OFF

FROM debian:bookworm-slim
COPY deploy/runtime-packages.txt /tmp/runtime-packages.txt
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      $(grep -vE '^\s*(#|$)' /tmp/runtime-packages.txt) \
 && rm -rf /var/lib/apt/lists/* /tmp/runtime-packages.txt \
 && useradd --system --no-create-home aloft
COPY --from=build /src/build/server/aloftd /src/build/clients/aloft /usr/local/bin/
COPY deploy/aloftd.yaml /etc/aloft/aloftd.yaml
USER aloft
EXPOSE 50051
ENTRYPOINT ["aloftd", "--config", "/etc/aloft/aloftd.yaml"]
