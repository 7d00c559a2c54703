# Writes a tiled bake's index once every shard of bake-job.yaml has completed
# (irv bake ... --merge); it fails, naming them, if tiles are missing.
apiVersion: batch/v1
kind: Job
metadata:
  name: irv-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: irv:latest
          imagePullPolicy: IfNotPresent
          command: ["irv"]
          args:
            - bake
            - /work/scene/open-yard.gltf
            - --config
            - /work/scene/yard-tiles.toml
            - -o
            - /work/out/world.irvset
            - --backend
            - cpu
            - --quiet
            - --merge
          volumeMounts:
            - name: work
              mountPath: /work
      volumes:
        - name: work
          persistentVolumeClaim:
            claimName: irv-work
