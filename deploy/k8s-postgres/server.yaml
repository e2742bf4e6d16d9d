# comvs-server on PostgreSQL: a Deployment with several replicas behind one Service. Jobs,
# leases and tokens live in the database (a lease is taken with SKIP LOCKED, every change is
# a compare-and-set, replicas tell each other of changes with NOTIFY), so replicas are
# interchangeable and may be scaled or rolled at any time; the files are on one
# ReadWriteMany volume every replica mounts. The Service is the base's (`../k8s/server.yaml`),
# which selects these pods as it selected the StatefulSet's.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: comvs-data
  labels:
    app.kubernetes.io/name: comvs
    app.kubernetes.io/component: server
spec:
  accessModes: [ReadWriteMany]
  # storageClassName: nfs-client   # one that offers ReadWriteMany
  resources:
    requests:
      # Uploaded captures and every job's artifacts live here: size for your jobs.
      storage: 200Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: comvs-server
  labels:
    app.kubernetes.io/name: comvs
    app.kubernetes.io/component: server
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: comvs
      app.kubernetes.io/component: server
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: comvs
        app.kubernetes.io/component: server
    spec:
      enableServiceLinks: false
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      # Replicas on different nodes where possible: losing a node keeps the service up.
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: comvs
              app.kubernetes.io/component: server
      containers:
        - name: server
          # Built with: docker build -f deploy/Containerfile --target server .
          image: registry.example.com/comvs/comvs-server:0.1.0
          imagePullPolicy: IfNotPresent
          envFrom:
            - configMapRef:
                name: comvs-server-config
          env:
            - name: COMVS_DATABASE
              valueFrom:
                secretKeyRef:
                  name: comvs-database
                  key: url
            - name: COMVS_CLIENT_TOKEN
              valueFrom:
                secretKeyRef:
                  name: comvs-tokens
                  key: client-token
            - name: COMVS_WORKER_TOKEN
              valueFrom:
                secretKeyRef:
                  name: comvs-tokens
                  key: worker-token
          ports:
            - name: http
              containerPort: 8080
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            initialDelaySeconds: 10
            periodSeconds: 20
            timeoutSeconds: 5
            failureThreshold: 3
          resources:
            requests:
              cpu: 500m
              memory: 256Mi
            limits:
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: [ALL]
          volumeMounts:
            - name: data
              mountPath: /data
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: comvs-data
        - name: tmp
          emptyDir: {}
