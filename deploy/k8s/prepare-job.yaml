# Solves a tiled bake's radiance cache once (irv bake ... --prepare), saved beside the
# index for every pod of bake-job.yaml to read; run it first.
apiVersion: batch/v1
kind: Job
metadata:
  name: irv-prepare
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: prepare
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
            - --prepare
          volumeMounts:
            - name: work
              mountPath: /work
      volumes:
        - name: work
          persistentVolumeClaim:
            claimName: irv-work
