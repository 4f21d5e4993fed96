# ActiveVital with containers: one service per process, the same processes as deploy/systemd.
#
# On the robot (host networking: the services reach the router on the robot's loopback, and the
# router listens on the robot's address for the second computer):
#   cp deploy/activevital.env.example deploy/activevital.env   # then edit it
#   docker compose -f deploy/compose.yaml up -d
# On the second computer (vision only, over mutual TLS to the robot's router):
#   cp deploy/second-computer.env.example deploy/second-computer.env
#   docker compose -f deploy/compose.yaml --profile second-computer up -d vision-second-computer
#
# Certificates and Zenoh configurations are read from /etc/activevital on the host (docs/deploy.md);
# recordings go to /var/lib/activevital/recordings. Logs go to the host's journal
# (journalctl CONTAINER_NAME=activevital-vitals). `$$` keeps a variable for the container's shell.

x-activevital: &activevital
  image: activevital:0.1.0
  build:
    context: ..
    dockerfile: deploy/Dockerfile
  network_mode: host
  env_file: activevital.env
  environment:
    PYTHONUNBUFFERED: "1"
    OMP_NUM_THREADS: "1"
  volumes:
    - /etc/activevital:/etc/activevital:ro
  restart: on-failure
  stop_signal: SIGTERM
  stop_grace_period: 10s
  logging:
    driver: journald
  depends_on:
    router:
      condition: service_started

services:
  router:
    <<: *activevital
    container_name: activevital-router
    entrypoint: ["/bin/sh", "-c", "exec activevital router $$ACTIVEVITAL_ARGS_ROUTER"]
    depends_on: {}

  radar-ingest:
    <<: *activevital
    container_name: activevital-radar-ingest
    entrypoint: ["/bin/sh", "-c", "exec activevital radar-ingest $$ACTIVEVITAL_ARGS_RADAR_INGEST"]
    # The radar's USB serial device (Infineon) or the DCA1000's UDP stream on the host network.
    devices:
      - /dev/ttyACM0:/dev/ttyACM0

  camera:
    <<: *activevital
    container_name: activevital-camera
    entrypoint: ["/bin/sh", "-c", "exec activevital camera $$ACTIVEVITAL_ARGS_CAMERA"]
    # A RealSense camera needs the USB bus.
    volumes:
      - /etc/activevital:/etc/activevital:ro
      - /dev/bus/usb:/dev/bus/usb
    device_cgroup_rules:
      - "c 189:* rmw"

  # Vision on the robot itself, for robots without a second computer: --profile vision-on-robot.
  vision:
    <<: *activevital
    container_name: activevital-vision
    profiles: ["vision-on-robot"]
    entrypoint: ["/bin/sh", "-c", "exec activevital vision $$ACTIVEVITAL_ARGS_VISION"]

  controller:
    <<: *activevital
    container_name: activevital-controller
    entrypoint: ["/bin/sh", "-c", "exec activevital controller $$ACTIVEVITAL_ARGS_CONTROLLER"]

  arm:
    <<: *activevital
    container_name: activevital-arm
    entrypoint: ["/bin/sh", "-c", "exec activevital arm $$ACTIVEVITAL_ARGS_ARM"]

  vitals:
    <<: *activevital
    container_name: activevital-vitals
    entrypoint: ["/bin/sh", "-c", "exec activevital vitals $$ACTIVEVITAL_ARGS_VITALS"]

  recorder:
    <<: *activevital
    container_name: activevital-recorder
    entrypoint:
      - /bin/sh
      - -c
      - exec activevital record -o "/var/lib/activevital/recordings/$${ACTIVEVITAL_ROBOT_ID}-$$(date +%Y%m%d-%H%M%S).mcap" $$ACTIVEVITAL_ARGS_RECORDER
    volumes:
      - /etc/activevital:/etc/activevital:ro
      - /var/lib/activevital/recordings:/var/lib/activevital/recordings

  vision-second-computer:
    <<: *activevital
    container_name: activevital-vision
    profiles: ["second-computer"]
    env_file: second-computer.env
    entrypoint: ["/bin/sh", "-c", "exec activevital vision $$ACTIVEVITAL_ARGS_VISION"]
    # No router here: vision retries the robot's router over TLS until it answers.
    depends_on: {}
    # A GPU for the vision model.
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu]
