# Ray cluster launcher config for running viewil campaigns on machines you already have (on-prem / "local" provider).
#   ray up cluster/ray-cluster.yaml            # start the head and the workers over SSH
#   ray attach cluster/ray-cluster.yaml        # a shell on the head node
#   viewil campaign run campaigns/noise.toml --address auto --db runs/noise/results.db   # on the head node
#   ray down cluster/ray-cluster.yaml
# For a cloud provider, replace `provider` (and add `available_node_types`) as in Ray's example configs; the
# setup and start commands below stay the same. See cluster/README.md.
cluster_name: viewil

provider:
  type: local
  head_ip: 10.0.0.10            # the machine that runs the head (and the campaign driver, which owns the database)
  worker_ips: [10.0.0.11, 10.0.0.12]

auth:
  ssh_user: ubuntu
  # ssh_private_key: ~/.ssh/id_ed25519

max_workers: 2
upscaling_speed: 1.0
idle_timeout_minutes: 5

# the same viewil checkout (and so the same plugins) on every node: a trial must run the same code everywhere
file_mounts:
  /home/ubuntu/viewil: .
  # Ray 2.61's token authentication: every node gets the launching machine's token (make it first with
  # `ray get-auth-token --generate`; see cluster/README.md)
  /home/ubuntu/.ray/auth_token: ~/.ray/auth_token
rsync_exclude: [runs, .git, "**/__pycache__"]

setup_commands:
  - python3 -m venv ~/viewil-venv
  - ~/viewil-venv/bin/pip install --upgrade pip
  - ~/viewil-venv/bin/pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu
  - ~/viewil-venv/bin/pip install -e ~/viewil
  - echo 'export PATH=~/viewil-venv/bin:$PATH OMP_NUM_THREADS=1' >> ~/.bashrc

head_start_ray_commands:
  - ~/viewil-venv/bin/ray stop
  # no dashboard: campaigns report their own progress; num-cpus defaults to the machine's cores
  - OMP_NUM_THREADS=1 ~/viewil-venv/bin/ray start --head --port=6379 --include-dashboard=false --autoscaling-config=~/ray_bootstrap_config.yaml

worker_start_ray_commands:
  - ~/viewil-venv/bin/ray stop
  - OMP_NUM_THREADS=1 ~/viewil-venv/bin/ray start --address=$RAY_HEAD_IP:6379
