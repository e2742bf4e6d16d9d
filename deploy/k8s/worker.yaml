# GPU workers: one GPU per pod; scale with `kubectl scale deployment/comvs-worker --replicas=N`.
# Needs the NVIDIA device plugin (or GPU Operator) on the GPU nodes. A worker pod that
# disappears mid-job loses its lease after COMVS_LEASE_TTL_S and the job is retried elsewhere.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: comvs-worker
  labels:
    app.kubernetes.io/name: comvs
    app.kubernetes.io/component: worker
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: comvs
      app.kubernetes.io/component: worker
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 0
      maxUnavailable: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: comvs
        app.kubernetes.io/component: worker
    spec:
      enableServiceLinks: false
      terminationGracePeriodSeconds: 10
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      tolerations:
        - key: nvidia.com/gpu
          operator: Exists
          effect: NoSchedule
      containers:
        - name: worker
          # Built with: docker build -f deploy/Containerfile --target worker .
          image: registry.example.com/comvs/comvs-worker:0.1.0
          imagePullPolicy: IfNotPresent
          envFrom:
            - configMapRef:
                name: comvs-worker-config
          env:
            - name: COMVS_TOKEN
              valueFrom:
                secretKeyRef:
                  name: comvs-tokens
                  key: worker-token
            - name: COMVS_WORKER_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            # The NVIDIA toolkit injects the Vulkan driver only with the graphics capability.
            - name: NVIDIA_DRIVER_CAPABILITIES
              value: compute,graphics,utility
            - name: XDG_CACHE_HOME
              value: /work/.cache
          resources:
            requests:
              cpu: "2"
              memory: 8Gi
            limits:
              nvidia.com/gpu: 1
              memory: 32Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: [ALL]
          volumeMounts:
            - name: work
              mountPath: /work
            - name: tmp
              mountPath: /tmp
      volumes:
        # Scratch for the job being run (inputs, intermediate stages, outputs).
        - name: work
          emptyDir:
            sizeLimit: 100Gi
        - name: tmp
          emptyDir: {}
