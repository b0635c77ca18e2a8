# A KubeRay RayCluster for viewil campaigns (needs the KubeRay operator: https://docs.ray.io/en/latest/cluster/kubernetes/).
#   docker build -f cluster/Dockerfile -t <registry>/viewil:0.1.0 . && docker push <registry>/viewil:0.1.0
#   kubectl apply -f cluster/kuberay-raycluster.yaml
#   kubectl port-forward svc/viewil-head-svc 10001:10001
#   viewil campaign run campaigns/noise.toml --address ray://127.0.0.1:10001 --db runs/noise/results.db
# The driver (and so the results database) stays on the machine that runs `viewil campaign run`.
apiVersion: ray.io/v1
kind: RayCluster
metadata:
  name: viewil
  labels:
    app: viewil
spec:
  rayVersion: "2.61.0"            # must match the ray in the image and on the driver
  authOptions:
    mode: token                    # the operator makes the token secret and sets RAY_AUTH_TOKEN on every pod
  # the Ray autoscaler runs beside the head: it adds `sim` pods (up to maxReplicas) while actors wait for CPUs and
  # removes idle ones; a campaign's actor pool grows into the new pods as they join
  enableInTreeAutoscaling: true
  autoscalerOptions:
    upscalingMode: Default
    idleTimeoutSeconds: 300
    resources:
      requests: { cpu: 500m, memory: 512Mi }
      limits: { cpu: 500m, memory: 512Mi }
  headGroupSpec:
    rayStartParams:
      num-cpus: "0"               # the head schedules; trials run on the workers
      include-dashboard: "false"
    template:
      spec:
        containers:
          - name: ray-head
            image: <registry>/viewil:0.1.0
            env:
              - name: OMP_NUM_THREADS
                value: "1"
            ports:
              - containerPort: 6379
                name: gcs
              - containerPort: 10001
                name: client
            resources:
              requests: { cpu: "1", memory: 2Gi }
              limits: { cpu: "1", memory: 2Gi }
  workerGroupSpecs:
    - groupName: sim
      replicas: 1                 # the start; the autoscaler sets it between minReplicas and maxReplicas
      minReplicas: 1
      maxReplicas: 16
      rayStartParams: {}
      template:
        spec:
          containers:
            - name: ray-worker
              image: <registry>/viewil:0.1.0
              env:
                - name: OMP_NUM_THREADS
                  value: "1"
              # one PyBullet world per CPU: a campaign runs one actor per CPU present (at most --workers) and adds
              # actors as pods join; with --workers above the CPUs present, the driver asks the autoscaler for
              # that many CPUs (ray.autoscaler.sdk.request_resources), which is what adds pods
              resources:
                requests: { cpu: "4", memory: 4Gi }
                limits: { cpu: "4", memory: 4Gi }
