# A tiled irv bake as a Kubernetes Indexed Job: completion index I of N bakes shard I/N
# (irv bake ... --shard I/N) onto a shared volume, and merge-job.yaml then writes the index.
# See deploy/k8s/README.md for the image, the volume and the commands.
apiVersion: batch/v1
kind: Job
metadata:
  name: irv-bake
spec:
  completions: 4
  parallelism: 4
  completionMode: Indexed
  backoffLimitPerIndex: 2
  maxFailedIndexes: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: bake
          image: irv:latest
          imagePullPolicy: IfNotPresent
          env:
            - name: SHARDS
              value: "4"
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec irv bake /work/scene/open-yard.gltf --config /work/scene/yard-tiles.toml
              -o /work/out/world.irvset --backend cpu --quiet
              --shard "${JOB_COMPLETION_INDEX}/${SHARDS}"
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
          volumeMounts:
            - name: work
              mountPath: /work
      volumes:
        - name: work
          persistentVolumeClaim:
            claimName: irv-work
